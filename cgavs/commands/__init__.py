"""click subcommands of ``cgavs`` (one module per command), registered in ``cgavs.cli``."""
