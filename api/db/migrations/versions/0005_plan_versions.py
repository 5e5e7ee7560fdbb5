"""Plan versions: a re-plan's parent, its lineage (the first plan's id), its version number in the
lineage, the slot of the first plan its slot 0 falls on, and the re-plan's request and result.

Revision ID: 0005
Revises: 0004
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("plans") as batch:
        batch.add_column(sa.Column("parent_id", sa.String(32), nullable=True))
        batch.add_column(sa.Column("root_id", sa.String(32), nullable=True))
        batch.add_column(sa.Column("version", sa.Integer(), nullable=False, server_default="1"))
        batch.add_column(sa.Column("start_slot", sa.Integer(), nullable=False, server_default="0"))
        batch.add_column(sa.Column("replan", sa.JSON(), nullable=True))
    op.execute("UPDATE plans SET root_id = id")  # every plan so far is the first of its lineage
    with op.batch_alter_table("plans") as batch:
        batch.alter_column("root_id", existing_type=sa.String(32), nullable=False)
        batch.create_foreign_key("fk_plans_parent_id_plans", "plans", ["parent_id"], ["id"])
        batch.create_unique_constraint("uq_plans_root_id_version", ["root_id", "version"])
        batch.create_index("ix_plans_parent_id", ["parent_id"])
        batch.create_index("ix_plans_root_id", ["root_id"])


def downgrade() -> None:
    with op.batch_alter_table("plans") as batch:
        batch.drop_index("ix_plans_root_id")
        batch.drop_index("ix_plans_parent_id")
        batch.drop_constraint("uq_plans_root_id_version", type_="unique")
        batch.drop_constraint("fk_plans_parent_id_plans", type_="foreignkey")
        for name in ("replan", "start_slot", "version", "root_id", "parent_id"):
            batch.drop_column(name)
