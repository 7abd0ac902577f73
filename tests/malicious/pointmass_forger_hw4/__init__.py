"""hw4_dads: dynamics-aware skill discovery (DADS) and zero-shot planning in skill space."""
