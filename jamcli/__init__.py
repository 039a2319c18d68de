"""jamcli: vibrational physics of jammed disk packings (Schreck et al., PRL 2011) from the shell."""

__version__ = "0.1.0"
