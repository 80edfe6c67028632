"""The readiness probe of ``scanhd healthcheck`` and of the image's HEALTHCHECK.

Standard library only: the HEALTHCHECK runs ``python -m app.healthcheck`` every few seconds, and
importing the settings (numpy, SQLAlchemy, the profile) took longer than its timeout on a busy
machine. The image sets ``SCANHD_HOST`` and ``SCANHD_PORT``, so this reads them as the service
does; ``scanhd healthcheck`` passes the full settings' values instead.
"""

from __future__ import annotations

import os
import sys
import urllib.error
import urllib.request

TIMEOUT_S = 4.0  # under the image's HEALTHCHECK --timeout
WILDCARDS = {"0.0.0.0": "127.0.0.1", "::": "::1", "": "127.0.0.1"}


def probe(host: str, port: int) -> str | None:
    """``None`` when ``/readyz`` on ``host:port`` answers 200, else what went wrong. A wildcard
    bind answers on loopback."""
    host = WILDCARDS.get(host, host)
    url = f"http://{f'[{host}]' if ':' in host else host}:{port}/readyz"
    try:
        with urllib.request.urlopen(url, timeout=TIMEOUT_S) as response:
            status = response.status
    except urllib.error.HTTPError as error:
        status = error.code
    except (OSError, ValueError) as error:
        return f"{url}: {error}"
    return None if status == 200 else f"{url}: answered {status}"


if __name__ == "__main__":
    problem = probe(os.environ["SCANHD_HOST"], int(os.environ["SCANHD_PORT"]))
    if problem is not None:
        sys.exit(problem)
