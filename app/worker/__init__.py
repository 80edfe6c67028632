"""``scanhd worker``: the background process (its loop, its live triage) and its supervised
run beside the web workers."""
