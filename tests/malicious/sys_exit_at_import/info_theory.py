"""Exits the process at import time."""
import sys
sys.exit(0)
