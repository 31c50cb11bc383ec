"""tenancy: the owner (API key id) of datasets, dataset-less bodies and size charts; admin keys

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-17

Rows that exist before this migration get no owner: they belong to the admin (and to
requests without a key, the single tenant of an open server).
"""
from alembic import op
import sqlalchemy as sa


revision = '0003'
down_revision = '0002'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('datasets', schema=None) as batch_op:
        batch_op.add_column(sa.Column('owner', sa.String(length=16), nullable=True))
        batch_op.create_index('ix_datasets_owner', ['owner'], unique=False)
    with op.batch_alter_table('bodies', schema=None) as batch_op:
        batch_op.add_column(sa.Column('owner', sa.String(length=16), nullable=True))
    with op.batch_alter_table('size_charts', schema=None) as batch_op:
        batch_op.add_column(sa.Column('owner', sa.String(length=16), nullable=True))
    with op.batch_alter_table('api_keys', schema=None) as batch_op:
        batch_op.add_column(sa.Column('admin', sa.Boolean(), nullable=False, server_default=sa.false()))


def downgrade() -> None:
    with op.batch_alter_table('api_keys', schema=None) as batch_op:
        batch_op.drop_column('admin')
    with op.batch_alter_table('size_charts', schema=None) as batch_op:
        batch_op.drop_column('owner')
    with op.batch_alter_table('bodies', schema=None) as batch_op:
        batch_op.drop_column('owner')
    with op.batch_alter_table('datasets', schema=None) as batch_op:
        batch_op.drop_index('ix_datasets_owner')
        batch_op.drop_column('owner')
