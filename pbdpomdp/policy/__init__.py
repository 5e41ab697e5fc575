"""The policy layer of pbdpomdp (§4.4-§4.5; see docs/architecture.md, "Layers").

Modules: :mod:`~pbdpomdp.policy.gmm` (weighted EM / Q-EM, BIC, GMR), :mod:`~pbdpomdp.policy.critic`
(LWR value function, fitted policy evaluation, TD-error weights), :mod:`~pbdpomdp.policy.control`
(Eq. 4.5.2-4.5.5, GMMPolicy, WrenchPolicy, SearchAgent), :mod:`~pbdpomdp.policy.baselines`
(Greedy, Spiral, Random, noisy-greedy demonstrator), :mod:`~pbdpomdp.policy.registry`
(every policy by name: ``make(name, **options)``),
:mod:`~pbdpomdp.policy.learn` (DemoSet -> GMM / Q-EM / wrench policies) and
:mod:`~pbdpomdp.policy.base` (the Policy protocol). Import from the modules; this package imports
nothing eagerly.
"""
