"""Colours and line styles shared by every figure: the paper's Fig. 7 legend."""

#: controller -> matplotlib colour (Fig. 7: (a) cyan, (b) red, (c) green, (d) blue)
CONTROLLER_COLORS = {
    "unassisted": "#9e9e9e",
    "none": "#9e9e9e",
    "lqr": "#17becf",
    "risk-neutral": "#d62728",
    "risk-averse": "#2ca02c",
    "risk-seeking": "#1f77b4",
}
#: controller -> line style (Fig. 7: dotted, dash-dotted, dashed, solid)
CONTROLLER_STYLES = {"lqr": ":", "risk-neutral": "-.", "risk-averse": "--", "risk-seeking": "-"}
