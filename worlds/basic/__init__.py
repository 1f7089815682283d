"""The basic cell: one UR5 with a vacuum cup over named places (``world = "basic_cell"``)."""
