"""pythonfmu adapters for the plants and laws, and the FMU build.

``fmus.adapter`` holds the thin ``Fmi2Slave`` adapters, ``fmus/scripts/``
one script per FMU, ``fmus.build`` the build (into ``fmus/build/``). This
package is embedded in every FMU, so it imports nothing here.
"""
