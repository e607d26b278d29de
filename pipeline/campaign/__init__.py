"""A campaign, the domain: the campaign file, the catalogue of where its products go, MPM
ensembles and sweeps, and the bundled example. What runs them is ``spinsail.pipeline.orchestration``."""
