"""Training: the paper's three-phase recipe on cached synthetic pairs."""
