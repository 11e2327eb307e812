"""Shipped policies: small weight files trained by ``skysep train`` (see ``README.md`` here)."""
