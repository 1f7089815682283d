"""The zone line: stations that share a work zone, wired I/O between them (``world = "zone_line"``)."""
