"""usvctl: formation control for fleets of unmanned surface vessels (Fahimi 2005 l-psi / l-l laws)."""

__version__ = "0.1.0"
