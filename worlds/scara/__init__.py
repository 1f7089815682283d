"""The SCARA station's cell: a ClearCore-driven SCARA over a serial null modem, a fixed camera
(``world = "scara_cell"``)."""
