"""dvao.train"""
