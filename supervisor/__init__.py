"""Running the system on one machine: ``shapespectra serve`` starts the API, its rq workers and
(without REDIS_URL) two embedded Redis servers, and supervises them. The HTTP application is
:mod:`service` and the workers :mod:`worker`; neither imports this package.

* :mod:`supervisor.serve`: the serve command itself, which starts and stops everything;
* :mod:`supervisor.children`: supervised child processes, restarted with backoff when they exit;
* :mod:`supervisor.embedded_redis`: the embedded ``redis-server`` processes and their sockets;
* :mod:`supervisor.api`: the API in a thread of serve, or in N supervised processes on one socket;
* :mod:`supervisor.api_process`: one of those API processes (``python -m supervisor.api_process``);
* :mod:`supervisor.commands`: ``serve`` on the ``shapespectra`` command line (an entry point);
* :mod:`supervisor.settings`: serve's settings (workers, API processes, the embedded Redis).
"""
