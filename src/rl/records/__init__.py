"""What a run records of itself, for the studies that read it: its fingerprint (what
decides its learning: ``fingerprint.py`` records it, ``run_fingerprints.py`` reads it back),
the commit of each start, and its wall clock. Training writes these and never reads them
back, so nothing here can change what a run learns, and the fingerprint leaves this
package out of the code it hashes."""
