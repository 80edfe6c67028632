"""The review page and the stats page, server-rendered HTML; and the API docs page."""
