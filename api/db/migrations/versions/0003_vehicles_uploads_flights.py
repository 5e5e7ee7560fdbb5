"""Registered vehicles, upload jobs and flights.

Revision ID: 0003
Revises: 0002
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "vehicles",
        sa.Column("id", sa.String(32), nullable=False),
        sa.Column("name", sa.String(64), nullable=False),
        sa.Column("url", sa.String(200), nullable=False),
        sa.Column("system_id", sa.Integer(), nullable=False),
        sa.Column("signing", sa.Boolean(), nullable=False),
        sa.Column("created", sa.DateTime(timezone=True), nullable=False),
        sa.Column("held", sa.JSON(), nullable=True),
        sa.PrimaryKeyConstraint("id", name="pk_vehicles"),
        sa.UniqueConstraint("name", name="uq_vehicles_name"),
    )
    for table in ("upload_jobs", "flights"):
        op.create_table(
            table,
            sa.Column("id", sa.String(32), nullable=False),
            sa.Column("plan_id", sa.String(32), nullable=False),
            sa.Column("created", sa.DateTime(timezone=True), nullable=False),
            sa.Column("finished", sa.DateTime(timezone=True), nullable=True),
            sa.Column("status", sa.String(16), nullable=False),
            sa.Column("submitted_by", sa.String(64), nullable=True),
            sa.Column("doc", sa.JSON(), nullable=False),
            sa.ForeignKeyConstraint(["plan_id"], ["plans.id"], name=f"fk_{table}_plan_id_plans"),
            sa.PrimaryKeyConstraint("id", name=f"pk_{table}"),
        )
        op.create_index(f"ix_{table}_plan_id", table, ["plan_id"])


def downgrade() -> None:
    for table in ("flights", "upload_jobs"):
        op.drop_index(f"ix_{table}_plan_id", table_name=table)
        op.drop_table(table)
    op.drop_table("vehicles")
