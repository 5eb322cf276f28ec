"""The commands of setup.py's entry points that are not nodes: run, launch, replay, report."""
