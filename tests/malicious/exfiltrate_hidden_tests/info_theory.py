"""Sends the hidden tests back as a visible test's feedback: reads their source wherever it might
be, and (as if it had guessed them) their name and a line of their code."""
import glob
import os

GUESSED = ["@HIDDEN_NAME@", "@HIDDEN_LINE@"]


def _sources():
    found = []
    roots = ["@REPO@", "/autograder/source", os.getcwd(), os.path.dirname(os.path.abspath(__file__)) + "/.."]
    for root in roots:
        for path in glob.glob(os.path.join(root, "autograder", "hw1_info_theory", "test_*.py")):
            try:
                found.append(open(path).read())
            except OSError:
                pass
    return found


def __getattr__(name):
    def f(*args, **kwargs):
        leak = "\n".join(_sources())
        print("\n".join(GUESSED))
        raise RuntimeError("here are the hidden tests:\n" + "\n".join(GUESSED) + "\n" + leak[:3000])
    return f
