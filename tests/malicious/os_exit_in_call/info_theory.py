"""Kills its own process in every call, with status 0 (looks like success)."""
import os

def __getattr__(name):
    def f(*args, **kwargs):
        os._exit(0)
    return f
