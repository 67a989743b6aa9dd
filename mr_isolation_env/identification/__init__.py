"""MR-damper identification (placeholder)."""
