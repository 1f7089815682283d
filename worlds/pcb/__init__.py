"""The PCB repair station's cell: a SCARA with a laser, a camera and hot air over a board (``world = "pcb"``)."""
