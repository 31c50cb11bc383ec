"""updated_at on bodies and jobs (every change of the row): the lists' `updated_since` filter

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-18

Existing rows get the latest time they are known to have changed: a job its finish, last report,
start or creation; a body its claim or creation (a body's later writes left no time).
"""
from alembic import op
import sqlalchemy as sa


revision = '0006'
down_revision = '0005'
branch_labels = None
depends_on = None


def upgrade() -> None:
    for table in ('bodies', 'jobs'):
        with op.batch_alter_table(table, schema=None) as batch_op:
            batch_op.add_column(sa.Column('updated_at', sa.DateTime(timezone=True), nullable=True))
    op.execute("UPDATE bodies SET updated_at = COALESCE(claimed_at, created_at)")
    op.execute("UPDATE jobs SET updated_at = COALESCE(finished_at, heartbeat_at, started_at, created_at)")
    op.create_index('ix_bodies_updated_at', 'bodies', ['updated_at'], unique=False)
    op.create_index('ix_jobs_updated_at', 'jobs', ['updated_at'], unique=False)


def downgrade() -> None:
    op.drop_index('ix_jobs_updated_at', table_name='jobs')
    op.drop_index('ix_bodies_updated_at', table_name='bodies')
    for table in ('jobs', 'bodies'):
        with op.batch_alter_table(table, schema=None) as batch_op:
            batch_op.drop_column('updated_at')
