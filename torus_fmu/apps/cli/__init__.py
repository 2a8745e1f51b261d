"""The ``torus-fmu`` command: the parser and the commands (:mod:`.main`), the pieces every
command line shares (:mod:`.arguments`), and one module per larger command
(``linearize``, ``sweep``, ``animate``)."""
