"""Scenarios: the thesis studies and missions, run in-process or over a link."""
