"""The suite's environments; each task family in its own subpackage."""
