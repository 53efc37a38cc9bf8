"""The target side: what the target is and how the source maps onto it."""
