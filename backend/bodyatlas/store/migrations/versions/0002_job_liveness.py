"""job liveness: heartbeat and in-flight deliveries per stage

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-17

`jobs.heartbeat_at` is the time of the job's last report; `jobs.deliveries` counts, per
stage, the starts not followed by an orderly exit (a worker died in them). The reaper
and the redelivery cap read them.
"""
from alembic import op
import sqlalchemy as sa


revision = '0002'
down_revision = '0001'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.add_column(sa.Column('heartbeat_at', sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column('deliveries', sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.drop_column('deliveries')
        batch_op.drop_column('heartbeat_at')
