"""SDN's algorithm, apart from lerobot's plumbing: settings (``config``), what policies can do
(``capabilities``), negative observations (``corruption``), the methods and their registry (``methods``), the
selection math (``selection``, pure torch), one replanning step and its record (``step``), and the runner that
puts a step together (``runner``)."""
