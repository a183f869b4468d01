"""The engine: one steppable loop and its plug-ins.

``simulation``  the stepper, :class:`~swarmshaper.engine.simulation.Simulation`
``world``       alive robots with stable ids, row-aligned data
``events``      robots joining and leaving
``brain``       the interface every robot's decision code implements
``localview``   what one robot knows (its view), and all views stacked
``sensors/``    neighbours within R, leaders, borders, localisation
``comms``       the Chapter 2 IDs-only channel;  ``tracking``: track labels
``dynamics/``   single integrator (2.1), discrete (3.7), two-wheeled (6.1)
``adapters``    velocity commands on wheeled robots
``safety/``     command filters (separation, the Chapter 2 anchor guard)
``plant``       what moves the robots (simulated, or a lab)
``measure``     the measure interface; ``stop``: stop rules; ``recorder``: recordings
"""
