"""Optional adapters to other tools (the traffic library). The core never imports this package."""
