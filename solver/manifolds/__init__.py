"""Self-motion manifolds: pre-image components (``components.self_motion``: seeding, 1-D tracing, 2-D spiral,
singular seeds, Newton projection), their bounding boxes by NLP extrema (``bounds``), certified pre-image paths
for any redundancy (``preimage``: joint ranges; ``certificate``, ``graph``, ``walks``)."""
