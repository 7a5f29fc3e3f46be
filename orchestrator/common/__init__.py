"""Helpers every layer uses: errors, JSON, typed text, interrupts, provenance, budgets.
Imports nothing of robocosim.
"""
