"""The ``gcqap-mission`` command line."""

from gcqap_mission.cli.app import main

__all__ = ["main"]
