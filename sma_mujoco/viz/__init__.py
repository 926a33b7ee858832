"""Looking at results: matplotlib figures (characterisation, control experiments, grip
cycles), rerun recordings of grip cycles, headless frames and videos of the scene's
cameras (``render``, through the GL backend ``gl`` chooses) and MuJoCo's live viewer
(``view``)."""
