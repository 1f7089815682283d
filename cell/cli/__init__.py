"""The `cell` command. Each ``cmd_*.py`` module here adds its commands through `register()`."""
