"""Project tests of hw6_her's shared code: the goal environments and the HER storage."""
