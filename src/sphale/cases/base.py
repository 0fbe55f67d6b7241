"""The case protocol (pyro2 style: a module of functions plus a TOML file of the same stem).

A case module ``sphale.cases.<module>`` defines:

``NAME``                                  the built-in case name (``sphale cases``)
``DESCRIPTION``                           one line
``resolve(cfg) -> cfg``                   fill the values derived from the template
                                          section (e.g. c0 = 10 U), return a new config
``make_particles(cfg) -> ParticleArrays`` the initial real particles
``boundaries(cfg) -> Boundaries``         walls, periodic box, inlets, outlets
``estimate(cfg) -> Count``                optional: the particles counted before any is made
                                          (sphale.estimate; default: count_generic, from the
                                          case file's fluid blocks and inlets)
``init_case_state(state, solver) -> dict`` optional: named NumPy arrays the case
                                          accumulates (saved in every checkpoint)
``on_step(state, solver)``                optional: sampling after each step
``live_metric(state, solver)``            optional: (label, value) for the progress bar
``summary(state, solver) -> dict``        the case's metrics for summary.json
``write_outputs(state, solver, out_dir)`` optional: case files (csv, png)
``plot(out_dir)``                         optional: redraw figures from the run's files
"""
