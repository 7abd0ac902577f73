"""The course autograder: handout generation, sandboxed grading, reports.

``python -m autograder --help`` lists the commands; ``autograder/README.md`` explains how graded
tests are written.
"""
