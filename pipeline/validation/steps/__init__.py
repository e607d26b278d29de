"""The functions a campaign's stages call, one module per kind of stage.

Each module imports only what its stage needs: the runner hashes the spinsail modules a
stage's function reaches through imports (:func:`spinsail.pipeline.orchestration.runner.code_digests`),
so a module here that imported more would make its stage rerun on changes it does not see.
"""
