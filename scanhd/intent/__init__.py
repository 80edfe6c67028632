"""Reading the intent slots, the object and the surface from embeddings (the slots encoding)."""
