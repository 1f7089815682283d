"""The sorting line of paper 002: belts, objects, the stereo rig and the arms' slave bus
(``world = "sorting_line"``)."""
