"""Label Studio interop: the review queue as Label Studio tasks, and annotations back as verdicts.

``config`` writes the labelling config, ``tasks`` exports queue items with their predictions,
``annotations`` reads a Label Studio JSON export and applies it through the review queue.
"""
