"""The QC station's cell: a feeder, cameras over a table, a UR5 with a cup, accept and reject bins
(``world = "qc_cell"``)."""
