"""dvao.bench"""
