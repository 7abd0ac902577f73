"""The course's assignments, one package per homework (hw1_info_theory, hw2_soft_q, ...)."""
