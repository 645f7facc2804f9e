"""Result files and figures: staged writing, netCDF reading, results.nc, plots, comparisons; knows no case files."""
