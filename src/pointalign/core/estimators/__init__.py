"""Closed-form and adjusted estimators of a transform from point pairs, and what they say of their geometry."""
