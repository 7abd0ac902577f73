"""Course assignments: solutions/ holds the reference, assignments/ the generated handouts."""
