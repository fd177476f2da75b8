"""Readers and writers of profiles, scans, point clouds and meshes: mm and a validity mask, never
writing to their input (docs/design.md, "io")."""
from deburr_lab.io.cloud import read_point_cloud, write_point_cloud
from deburr_lab.io.csv import read_profile_csv, read_scan_csv, write_profile_csv, write_scan_csv
from deburr_lab.io.formats import read_scan
from deburr_lab.io.npz import read_scan_npz, write_scan_npz
from deburr_lab.io.scan import Profile, Scan
from deburr_lab.io.sick import SICK_FILES, load_sick, read_sick_json

__all__ = [
    'Profile',
    'Scan',
    'SICK_FILES',
    'read_profile_csv',
    'read_scan_csv',
    'read_scan_npz',
    'read_sick_json',
    'read_point_cloud',
    'read_scan',
    'load_sick',
    'write_profile_csv',
    'write_scan_csv',
    'write_scan_npz',
    'write_point_cloud',
]
