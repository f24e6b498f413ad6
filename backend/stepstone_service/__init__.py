"""The Stepstone service: storage, the job queue and runner, and the HTTP API.

Layers, importing one way: `api` (web) -> service modules (`runner`, `storage`,
`motion`) -> `stepstone.methods` (algorithms) -> `stepstone` simulation. The
web layer imports neither MuJoCo nor Ray.
"""
