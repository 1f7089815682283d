"""Mobile robots (AMR), ``kind = "amr"``: simulated only until a real adapter exists."""
